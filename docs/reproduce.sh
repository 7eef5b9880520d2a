#!/usr/bin/env bash
# Regenerates every figure and table of docs/paper-reproduction.md.
# Run from the repository root after scripts/bootstrap.sh:  bash docs/reproduce.sh [WORKERS]
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-2}
GD=".venv/bin/gear-dynamics"
F=docs/figures
D=docs/data
mkdir -p "$F" "$D"

# Fig. 3: bifurcation in xi at omega_m = 1.06, bbar = 1, swept up and down (continuation)
$GD bifurcate --param xi --start 0.02 --stop 0.12 --num 201 --direction both --workers 1 \
    --out $D/fig03_xi.npz --plot $F/fig03_xi.png --title "Fig. 3: xi sweep, omega_m 1.06, up and down"

# Figs. 4-9: the four panels at the paper's damping values, each from the initial state
for xi in 0.03 0.045 0.06 0.075 0.081 0.1; do
  $GD figure --set xi=$xi --periods 300 --out $F/fig_xi_$xi.png
  $GD classify --set xi=$xi --points 200 > $D/classify_xi_$xi.json
done

# Fig. 10: bifurcation in omega_m for xi = 0.07, 0.1, 0.12, 0.15
for xi in 0.07 0.1 0.12 0.15; do
  $GD bifurcate --param omega_m --start 0.5 --stop 2.0 --num 301 --set xi=$xi --workers "$W" \
      --out $D/fig10_omega_xi$xi.npz --plot $F/fig10_omega_xi$xi.png --title "Fig. 10: omega_m sweep, xi $xi"
done

# Fig. 11: bifurcation in backlash at omega_m = 0.85, xi = 0.07
$GD bifurcate --param backlash --start 0.05 --stop 3.0 --num 201 --set omega_m=0.85 --set xi=0.07 --workers "$W" \
    --out $D/fig11_backlash.npz --plot $F/fig11_backlash.png --title "Fig. 11: backlash sweep, omega_m 0.85, xi 0.07"

# Fig. 12: Poincare maps for omega_m in [1.45, 1.55] at xi = 0.07
for om in 1.45 1.47 1.49 1.51 1.53 1.55; do
  $GD figure --set xi=0.07 --set omega_m=$om --periods 400 --out $F/fig12_omega_$om.png
  $GD classify --set xi=0.07 --set omega_m=$om --points 200 > $D/classify_fig12_omega_$om.json
done

# The paper's unknowns: the xi sweep of Fig. 3 under other readings
$GD bifurcate --param xi --start 0.02 --stop 0.12 --num 101 --config config/physical.yaml --workers "$W" \
    --out $D/unk_geometric_ratio.npz --plot $F/unk_geometric_ratio.png --title "xi sweep, geometric ratio 4.849"
$GD bifurcate --param xi --start 0.02 --stop 0.12 --num 101 --set planet_phasing=in_phase --workers "$W" \
    --out $D/unk_in_phase.npz --plot $F/unk_in_phase.png --title "xi sweep, planets in phase"
for ka in 0.1 0.3; do
  $GD bifurcate --param xi --start 0.02 --stop 0.12 --num 101 --set k_a_ratio=$ka --workers "$W" \
      --out $D/unk_ka$ka.npz --plot $F/unk_ka$ka.png --title "xi sweep, k_a / k_m = $ka"
done
for t in 100 300; do
  $GD bifurcate --param xi --start 0.02 --stop 0.12 --num 101 --set torque_in=$t --workers "$W" \
      --out $D/unk_torque$t.npz --plot $F/unk_torque$t.png --title "xi sweep, T_in = $t N m"
done
$GD bifurcate --param xi --start 0.02 --stop 0.12 --num 101 --config config/physical.yaml --set k_a_ratio=0.3 \
    --set planet_phasing=in_phase --workers "$W" \
    --out $D/unk_combined.npz --plot $F/unk_combined.png --title "xi sweep, geometric, in phase, k_a/k_m 0.3"

# a regime map the paper does not have
# each row one continuation along omega_m from the initial state (--workers runs rows side by side)
$GD regime-map --x omega_m 0.5 2.0 61 --y xi 0.02 0.16 29 --points 60 --lyapunov-periods 200 --workers 1 \
    --out $D/regime_map.npz --plot $F/regime_map.png

.venv/bin/python docs/summarise_reproduction.py > $D/summary.md

# production: the fastest bake within RMSE 0.005 of rays on all three shared scenes: the
# horizon search at 48 directions (delft.glb: 0.0046 in 31 s; Embree at 256 rays misses
# the budget, and at about 360 rays, which the grid does not hold, would take about as
# long). Measured with baker tradeoff; the README's "Presets" shows the table and
# `python benchmarks/presets.py` measures it again.
#   baker bake scene.glb -o out/ --config configs/presets/production.yaml
shading:
  method: horizon
horizon:
  directions: 48

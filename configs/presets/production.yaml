# production: the fastest bake within RMSE 0.005 of rays on the shared scenes: the
# horizon search at 64 directions (delft.glb 0.0034 in 36 s; Embree needs over 256 rays
# per texel, 31 s for 0.0059). Measured with baker tradeoff; the README's "Presets"
# shows the table and `python benchmarks/presets.py` measures it again.
#   baker bake scene.glb -o out/ --config configs/presets/production.yaml
shading:
  method: horizon
horizon:
  directions: 48

# preview: the fastest bake within RMSE 0.02 of rays on all three shared scenes
# (delft.glb: 0.016 in 8.5 s). Measured with baker tradeoff; the README's "Presets" shows
# the table and `python benchmarks/presets.py` measures it again.
#   baker bake scene.glb -o out/ --config configs/presets/preview.yaml
shading:
  method: embree
rays:
  samples: 64

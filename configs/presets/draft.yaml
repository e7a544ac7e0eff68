# draft: the fastest bake within RMSE 0.05 of rays on all three shared scenes (delft.glb:
# 0.043 in 3.7 s, against 0.0071 in 19 s at the defaults). Measured with baker tradeoff;
# the README's "Presets" shows the table and `python benchmarks/presets.py` measures it
# again.
#   baker bake scene.glb -o out/ --config configs/presets/draft.yaml
shading:
  method: embree
rays:
  samples: 16

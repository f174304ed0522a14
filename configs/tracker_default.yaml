# motskit tracker preset 'default' (mirrors motskit.tracking.config.PRESETS;
# regenerate with motskit.tracking.config.preset_yaml)
car:
  emb_scale: 1.0
  emb_offset: 0.0
  iou_weight: 0.7333267267862451
  threshold: -8.000964047170747
  recovery: 0.5
pedestrian:
  emb_scale: 1.0
  emb_offset: 0.0
  iou_weight: 0.4018455127251079
  threshold: -9.089978404524484
  recovery: 1.0
gate:
  centre: 0.8
  new: 1.5
  area_ratio: 3.0
motion:
  predict: true
  momentum: 0.5
  cmc_min_tracks: 3
appearance:
  momentum: 0.8
  max_dist: 2.0
  close: 1.0
  cost_limit: 2.5
  reid_keep_alive: 60
lifecycle:
  keep_alive: 8
  birth_score: 0.5
  min_hits: 1
  lost_per_hit: 3.0
stitch:
  max_gap: 3
  gate: 1.0
  growth: 0.25
  fit: 5
  area_ratio: 2.0
  min_flow: 3

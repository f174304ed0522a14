# motskit tracker preset 'pointtrack' (mirrors motskit.tracking.config.PRESETS;
# regenerate with motskit.tracking.config.preset_yaml)
car:
  emb_scale: 1.0091
  emb_offset: 8.8102
  iou_weight: 0.74
  threshold: 0.8166
  recovery: 0.0
pedestrian:
  emb_scale: 1.3438
  emb_offset: 9.4471
  iou_weight: 0.54
  threshold: 0.4799
  recovery: 0.0
gate:
  centre: 0.0
  new: 0.0
  area_ratio: 0.0
motion:
  predict: false
  momentum: 0.5
  cmc_min_tracks: 0
appearance:
  momentum: 0.0
  max_dist: 0.0
  close: 0.0
  cost_limit: 0.0
  reid_keep_alive: 0
lifecycle:
  keep_alive: 30
  birth_score: 0.0
  min_hits: 1
  lost_per_hit: 0.0
stitch:
  max_gap: 0
  gate: 1.0
  growth: 0.25
  fit: 5
  area_ratio: 2.0
  min_flow: 3

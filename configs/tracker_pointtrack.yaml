# motskit tracker preset 'pointtrack' (mirrors motskit.tracking.config.PRESETS;
# regenerate with motskit.tracking.config.preset_yaml)
car:
  emb_scale: 1.0091
  emb_offset: 8.8102
  iou_weight: 0.74
  centre_weight: 0.0
  threshold: 0.8166
  min_iou: 0.0
  min_iou_max_gap: 0
  gate: false
  gate_base: 1.0
  gate_growth: 0.5
  gate_new: 0.0
  gate_max_area_ratio: 0.0
  motion: false
  iou_motion: false
  velocity_momentum: 0.5
  max_predict_gap: 30
  keep_alive: 30
  birth_score: 0.0
  match_score: 0.0
  min_hits: 1
  emb_momentum: 0.0
pedestrian:
  emb_scale: 1.3438
  emb_offset: 9.4471
  iou_weight: 0.54
  centre_weight: 0.0
  threshold: 0.4799
  min_iou: 0.0
  min_iou_max_gap: 0
  gate: false
  gate_base: 1.0
  gate_growth: 0.5
  gate_new: 0.0
  gate_max_area_ratio: 0.0
  motion: false
  iou_motion: false
  velocity_momentum: 0.5
  max_predict_gap: 30
  keep_alive: 30
  birth_score: 0.0
  match_score: 0.0
  min_hits: 1
  emb_momentum: 0.0

# motskit tracker preset 'paper' (mirrors motskit.tracking.config.PRESETS;
# regenerate with motskit.tracking.config.preset_yaml)
car:
  emb_scale: 1.0
  emb_offset: 0.0
  iou_weight: 0.7333267267862451
  centre_weight: 0.0
  threshold: -8.000964047170747
  min_iou: 0.0
  min_iou_max_gap: 0
  gate: true
  gate_base: 1.0
  gate_growth: 0.0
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
  emb_scale: 1.0
  emb_offset: 0.0
  iou_weight: 0.4018455127251079
  centre_weight: 0.0
  threshold: -9.089978404524484
  min_iou: 0.0
  min_iou_max_gap: 0
  gate: true
  gate_base: 1.0
  gate_growth: 0.0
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

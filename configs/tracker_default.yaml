# motskit tracker preset 'default' (mirrors motskit.tracking.config.PRESETS;
# regenerate with motskit.tracking.config.preset_yaml)
car:
  emb_scale: 1.0
  emb_offset: 0.0
  iou_weight: 0.7333267267862451
  centre_weight: 0.1
  threshold: -8.000964047170747
  min_iou: 0.01
  min_iou_max_gap: 0
  gate: true
  gate_base: 1.0
  gate_growth: 0.1
  gate_new: 2.0
  gate_max_area_ratio: 0.0
  motion: true
  iou_motion: true
  velocity_momentum: 0.5
  max_predict_gap: 30
  keep_alive: 8
  birth_score: 0.5
  match_score: 0.0
  min_hits: 1
  emb_momentum: 0.8
pedestrian:
  emb_scale: 1.0
  emb_offset: 0.0
  iou_weight: 0.4018455127251079
  centre_weight: 0.1
  threshold: -9.089978404524484
  min_iou: 0.0
  min_iou_max_gap: 0
  gate: true
  gate_base: 1.0
  gate_growth: 0.1
  gate_new: 2.0
  gate_max_area_ratio: 3.0
  motion: true
  iou_motion: true
  velocity_momentum: 0.5
  max_predict_gap: 30
  keep_alive: 8
  birth_score: 0.5
  match_score: 0.0
  min_hits: 1
  emb_momentum: 0.8

# ablation_small_joint.yaml with the paper's depth-flow consistency (px, both sides learn): the
# setting that collapses (jointgeo/config.py). Same command with this --config and another --out.
base: ablation_small_joint.yaml

loss:
  depth_flow_consistency_form: paper
  depth_flow_consistency_detach: none

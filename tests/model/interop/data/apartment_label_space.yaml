# The label space of tests/model/interop/apartment.py's apartment, in Hydra's layout
# (config/label_spaces/*.yaml). Only `label_names` is read; the other keys are Hydra's own.
---
total_semantic_labels: 22
dynamic_labels: []
invalid_labels: [0]
label_names:
  - {label: 0, name: unlabeled}
  - {label: 1, name: wall}
  - {label: 2, name: floor}
  - {label: 3, name: ceiling}
  - {label: 4, name: door}
  - {label: 5, name: window}
  - {label: 6, name: sofa}
  - {label: 7, name: chair}
  - {label: 8, name: bed}
  - {label: 9, name: cabinet}
  - {label: 10, name: shelving}
  - {label: 11, name: plant}
  - {label: 12, name: table}
  - {label: 13, name: tv_monitor}
  - {label: 14, name: sink}
  - {label: 15, name: toilet}
  - {label: 16, name: towel}
  - {label: 17, name: picture}
  - {label: 18, name: cushion}
  - {label: 19, name: lamp}
  - {label: 20, name: refrigerator}
  - {label: 21, name: misc}

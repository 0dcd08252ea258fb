title: "Example 391: robot control methods at a glance"
source: "Chapter 15, Example 391 (a survey, not a computation)"
notes:
  - "Shown as a table here and in results/index; the methods the pipeline implements are computed torque (15.34) and the linear laws (15.71)-(15.74), (15.93), (15.97)."
assumptions:
  - "None: the example is descriptive."
stages:
  analysis:
    - {kind: method_survey}

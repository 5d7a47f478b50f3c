# Every artefact of the paper: Table I and Figures 4-9.
name: paper
description: All of the paper's experiments
include:
  - table1_fig4_fig6_fig7.yaml
  - fig5.yaml
  - fig8.yaml
  - fig9.yaml

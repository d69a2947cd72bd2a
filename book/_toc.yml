# Table of contents: the introduction, the eight notebooks (book/notebooks: their solved versions,
# written by _ext/exercises.py at each build),
# the Results chapter rendering the committed full run in book/results/, and the reference pages
# (engineering notes, command reference).
format: jb-book
root: intro
parts:
  - caption: Notebooks
    chapters:
      - file: notebooks/01_bilateral_control
      - file: notebooks/02_wiping_task
      - file: notebooks/03_demonstrations
      - file: notebooks/04_model
      - file: notebooks/05_training
      - file: notebooks/06_directives
      - file: notebooks/07_ablation
      - file: notebooks/08_evaluation
  - caption: Results
    chapters:
      - file: results
  - caption: Reference
    chapters:
      - file: teaching
      - file: engineering
      - file: commands

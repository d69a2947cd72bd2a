# Jupyter Book 1 (Sphinx + MyST-NB) configuration. Builds offline:
#   jupyter-book build --warningiserror --nitpick --keep-going book/
# in full mode, as CI builds it (BIMODE_EDU_QUICK=1 would give the notebooks' quick outputs).
title: bimode-edu
author: bimode-edu contributors
copyright: "2026"
logo: ""
only_build_toc_files: true
exclude_patterns: [_build, "**/.ipynb_checkpoints"]

execute:
  # Every notebook is executed at build time (outputs are never committed). The kernel inherits the
  # environment, so BIMODE_EDU_QUICK=1 selects quick mode; a failing cell fails the build.
  execute_notebooks: force
  allow_errors: false
  run_in_temp: false
  # Full mode loads the published policies; where none match (another dataset or configuration),
  # notebook 07 would train all twelve (about an hour): run `bimode-edu reproduce` first, then
  # build (a cell that runs past 30 min fails the build rather than hang it).
  timeout: 1800

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  use_download_button: true
  home_page_in_navbar: true

launch_buttons:
  binderhub_url: ""
  jupyterhub_url: ""
  thebe: false
  colab_url: ""

parse:
  myst_enable_extensions: [dollarmath, amsmath, colon_fence]

sphinx:
  # MathJax is served from the book itself (sphinx-mathjax-offline), not from a CDN.
  extra_extensions: ["sphinx-mathjax-offline"]
  local_extensions:
    exercises: _ext
    offline: _ext
    kernels: _ext
    cell_timing: _ext
  config:
    html_static_path: ["_static"]
    html_css_files: ["fit.css"]
    html_show_copyright: false
    html_show_sphinx: false
    # A static page cannot run widget callbacks; without this MyST-NB would load require.js and the
    # ipywidgets manager from CDNs for pages with widgets. The sliders work in JupyterLab.
    nb_ipywidgets_js: {}
    # The results folder is copied verbatim into the site root, so that the meshcat HTML files
    # the Results page embeds in iframes are served beside it (cpu/rollout_force_*.html).
    html_extra_path: ["results"]
    nb_merge_streams: true
    # A failing notebook stops the build (not only a warning) and prints its traceback.
    nb_execution_raise_on_error: true
    nb_execution_show_tb: true

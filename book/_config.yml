# Jupyter Book 1 (Sphinx) configuration; builds offline: `jupyter-book build book/`.
title: bimode-edu
author: bimode-edu contributors
only_build_toc_files: true
execute:
  execute_notebooks: "off"
sphinx:
  config:
    html_show_copyright: false
    # The results folder is copied verbatim into the site root, so that the meshcat HTML files
    # the Results page embeds in iframes are served beside it (cpu/rollout_force_*.html).
    html_extra_path: ["results"]

# Jupyter Book 1 (Sphinx) configuration. The full book (executed notebooks, results chapter) comes
# with the book issue; this placeholder builds offline with `jupyter-book build book/`.
title: bimode-edu
author: bimode-edu contributors
execute:
  execute_notebooks: "off"
sphinx:
  config:
    html_show_copyright: false

format: jb-book
root: intro

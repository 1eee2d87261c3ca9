"""``python -m dmmgan``: the command line, also as torchrun starts it
(``torchrun --nproc_per_node K -m dmmgan train ...``)."""

from dmmgan.cli import main

main()

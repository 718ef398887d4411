"""``python -m asyncnav ...``: the command line (what ``torchrun -m asyncnav train`` runs)."""

from asyncnav.cli import main

raise SystemExit(main())

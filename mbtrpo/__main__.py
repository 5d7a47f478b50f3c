"""``python -m mbtrpo`` is the ``mbtrpo`` command."""

from mbtrpo.cli import console_main

console_main()

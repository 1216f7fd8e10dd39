"""`python -m mjx_mbrl.cli`: the `mjx-mbrl` command."""

from mjx_mbrl.cli.main import main

raise SystemExit(main())

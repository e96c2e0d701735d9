"""`python -m components.vision etc/vision.toml`: the object component (components/vision/objects.py)."""

from components.vision.objects import main

raise SystemExit(main())

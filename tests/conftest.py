"""The suite runs without the on-disk cache of timetables (essize.disk_cache): every test
computes what it checks, and the user's cache folder is not written. tests/test_disk_cache.py
turns it on, in a temporary folder."""

from __future__ import annotations

import os

os.environ["ESSIZE_CACHE"] = "0"

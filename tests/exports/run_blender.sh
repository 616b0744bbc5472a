#!/bin/sh
# Runs blender_import_test.py in headless Blender (Debian's `blender`):
#   run_blender.sh FORMAT DIR...
# Exit 77 (skipped) when blender is not installed, except under CI=true,
# where scripts/setup installs it and its absence is a failure.
here=$(dirname "$0")
if ! command -v blender > /dev/null 2>&1; then
  echo "blender not found (apt-get install blender, or sudo scripts/setup): the Blender import tests are skipped"
  if [ -n "$CI" ]; then exit 1; fi
  exit 77
fi
exec blender -b --factory-startup --python-exit-code 1 --python "$here/blender_import_test.py" -- "$@"

"""The pour: start the slosh nodes, tune, tilt forward and back, record, give the verdict."""

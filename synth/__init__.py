"""Labelled synthetic depth data: rendering, sensor noise, shards and the reader."""

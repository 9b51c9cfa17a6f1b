"""SensorPassThrough: a sensor that measures the plant's boundary signals exactly (the block of
tests/fmus/test_add_block.py, which follows docs/extending.md "A block" with it)."""

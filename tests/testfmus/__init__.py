"""Small purpose-built FMU facades for testing the master and the build (built by the same pipeline)."""

"""Readers and writers of motion file formats."""

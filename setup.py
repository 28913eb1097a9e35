"""Builds the firmware's Python bindings (cffi, API mode) during `pip install`."""

from setuptools import setup

setup(cffi_modules=["firmware/ffi_build.py:ffibuilder"])

"""The package's version, in a leaf module.

Its subpackages read it here without importing the package's ``__init__``, which sits
above them all (it registers the Gymnasium ids of :mod:`training.env.registration`).
"""

__version__ = "0.1.0"

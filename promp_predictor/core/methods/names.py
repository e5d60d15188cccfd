"""The names of the classification methods, as parameters and the command line take them.
Imports nothing, so that the parameter schema can name them without importing the methods."""

METHOD_NAMES = ("default", "paper", "euclidean")

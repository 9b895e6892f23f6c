"""`vismap figures`: the seed's figures, tables and animation (an application, above the library)."""

"""`vismap bench`: benchmark tables as ratios within one run (an application, above the library)."""

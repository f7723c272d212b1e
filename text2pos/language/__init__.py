"""Reading a description in a person's own words into hints (``reader.py``), with the
words people use for classes and colours (``lexicon.py``)."""

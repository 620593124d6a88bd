"""Building blocks of the sculpt zoo (``samples/zoo.py``): heads, the sculpted shell, the
strand layouts and the stage writer. Not part of the usdhair package."""

"""Hand protocol codecs (sans-IO), transports, the BH8-262 and BH8-280 drivers, the fake hand."""

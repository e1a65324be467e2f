"""How good an estimate is: trajectory association and alignment, APE, RPE, NEES/NIS (pure, arrays)."""

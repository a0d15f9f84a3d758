"""What a BVH file may hold: the largest length and the frame time range, for reader and writer alike."""

#: Largest magnitude accepted for a length (OFFSET, End Site, position channel). Far beyond
#: any physical length in any unit, and small enough that world positions (a sum over at
#: most a few million bones), their squares and their frame differences stay finite.
MAX_LENGTH = 1e100
#: Accepted ``Frame Time`` range in seconds: 1 ns to ~32 years per frame, so that the frame
#: rate, durations and velocities are finite numbers.
FRAME_TIME_RANGE = (1e-9, 1e9)

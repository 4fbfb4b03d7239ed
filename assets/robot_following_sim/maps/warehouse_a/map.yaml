image: map.png
mode: trinary
resolution: 0.1
origin:
- -16.6
- -20.400000000000002
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196

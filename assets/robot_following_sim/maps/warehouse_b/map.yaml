image: map.png
mode: trinary
resolution: 0.1
origin:
- -31.6
- -19.200000000000003
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196

# An event on the shift (simulator truth or detector output), as it happens.
std_msgs/Header header
string kind    # pick_failure | out_of_seam | turnaround | ...
string drum    # left | right | (empty)
string phase   # start | end | instant
string detail  # JSON object with the kind's own fields

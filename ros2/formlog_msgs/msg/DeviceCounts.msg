# One device's datagrams since the capture began (cumulative); nested in LinkCounts.

# The device's wire name.
string device
# Datagrams the Centre sent it (every kind).
uint64 sent
# Datagrams from it the gate admitted.
uint64 accepted
# Pings sent to it.
uint64 pings
# Pongs from it that answered a ping.
uint64 pongs
# Requests (cameras) or commands (robots) sent to it.
uint64 orders
# Measurements (cameras) or acks (robots) from it.
uint64 answers
# Times a datagram began a new session of it (a restart, or a hello in its name).
uint64 restarts
# True while nothing has been heard from it for longer than the silence bound (1 s).
bool silent

/* The observer kernel on two lanes: every CPU of the platform (_rigid_lanes.h). */
#define LANES 2
#define ROWS_NAME observer_rows_baseline
#define SINCOS_NAME sincos_values_baseline
#include "_rigid_lanes.h"

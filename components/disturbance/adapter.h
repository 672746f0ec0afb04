/* The disturbance generator's part of the native FMU state (native.h): the core of
 * components/disturbance/model.h (noise generators included: the state is plain data). */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    Disturbance dist;
} ModelInternal;

#endif

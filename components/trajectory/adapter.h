/* The trajectory's part of the native FMU state (native.h): the core of components/trajectory/model.h. */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    Trajectory traj;
} ModelInternal;

#endif

/* The sensor's part of the native FMU state (native.h): the core of components/sensor/model.h. */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    Sensor sensor;
} ModelInternal;

#endif

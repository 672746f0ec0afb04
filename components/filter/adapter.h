/* The filter's part of the native FMU state (native.h): the core of components/filter/model.h
 * (one struct for the Kalman filter and the ASIF). */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    Filter filter;
} ModelInternal;

#endif

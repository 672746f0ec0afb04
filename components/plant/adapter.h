/* The plant's part of the native FMU state (native.h): the core model of components/plant/model.h. */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    QuadrotorModel q;
    int warned_clamp; /* the eq 15 clamp warning is logged once */
} ModelInternal;

#endif

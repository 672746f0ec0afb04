/* The controller's part of the native FMU state (native.h): the core of components/controller/model.h. */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    Controller ctrl;
} ModelInternal;

#endif

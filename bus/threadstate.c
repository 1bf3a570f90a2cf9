/* bus._threadstate: keep the Python thread state of a thread Python did not create.
 *
 * zenoh's Python binding (pyo3) runs a callback on one of zenoh's own threads inside
 * PyGILState_Ensure / PyGILState_Release. On a thread without a thread state of its own, each
 * Ensure creates one and each Release deletes it again, so every message paid for a new thread
 * state, its frame stack mmap'd and munmap'd (a TLB shoot-down on every core), and cold caches:
 * measured on a zenoh ping-pong, 295 against 200 us of CPU per round trip (issue 17).
 *
 * pin() takes one more PyGILState_Ensure on the calling thread, once, and never releases it:
 * the thread's state then outlives each callback, and Release only hands the GIL back. It is
 * called with the GIL held, so this Ensure only counts. On a thread the interpreter created it
 * changes nothing that matters: such a thread's state is deleted when the thread ends, as always.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

static _Thread_local int pinned;

static PyObject *
pin(PyObject *self, PyObject *unused)
{
    if (!pinned) {
        pinned = 1;
        (void)PyGILState_Ensure();
    }
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"pin", pin, METH_NOARGS, "Keep this thread's Python thread state for the thread's life."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_threadstate",
    "Keep the thread state of a thread Python did not create (bus/threadstate.c).", -1, methods,
};

PyMODINIT_FUNC
PyInit__threadstate(void)
{
    return PyModule_Create(&module);
}

/* The FMU's GUID: must equal the guid attribute of modelDescription.xml (the build and a test
 * check it). Change both together whenever the variables or their meaning change. */
#ifndef QUADCOPTER_GUID_H
#define QUADCOPTER_GUID_H
#define QUADCOPTER_GUID "{bf46c209-a8bc-407c-99c9-39172a76e9f4}"
#endif

/* ATSAM3X8E (Arduino Due) memory layout, for cortex-m-rt's link.x.
 *
 * Flash: 512 KiB in two 256 KiB banks, contiguous from 0x0008_0000 (booting
 * from flash, GPNVM1 set by bossac -b, also mirrors it at 0x0).
 *
 * RAM: SRAM0 is 64 KiB at 0x2000_0000 and is mirrored at 0x2007_0000, directly
 * below SRAM1 (32 KiB at 0x2008_0000). The mirror gives one contiguous 96 KiB
 * block from 0x2007_0000 to 0x2008_8000; the Arduino core's own linker script
 * (flash.ld for arduino_due_x) uses the same origin and length. The stack
 * starts at the top (0x2008_8000, in SRAM1) and grows down towards .bss.
 */
MEMORY
{
  FLASH : ORIGIN = 0x00080000, LENGTH = 512K
  RAM   : ORIGIN = 0x20070000, LENGTH = 96K
}
